"""librosa 0.11.0 doing what `choreo music analyze` does: load at 22050 Hz mono, onset strength,
beat tracking (tempo and beats), RMS (frame 2048, hop 512).

Run alone (used for the cold, fresh-process timing): python librosa_peer.py TRACK
"""

import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np

SR = 22050


def analyze(path):
    """Tempo (BPM), beat times (s), duration (s) and the number of RMS frames of one track."""
    import librosa

    y, sr = librosa.load(path, sr=SR, mono=True)
    onset = librosa.onset.onset_strength(y=y, sr=sr)
    tempo, beats = librosa.beat.beat_track(onset_envelope=onset, sr=sr, units="time")
    rms = librosa.feature.rms(y=y, frame_length=2048, hop_length=512)[0]
    return {
        "duration_s": len(y) / sr,
        "tempo_bpm": float(np.atleast_1d(tempo)[0]),
        "beats_s": [float(b) for b in beats],
        "rms_frames": int(rms.shape[0]),
    }


def beat_f_measure(reference, estimated, window_s=0.07):
    """F-measure of estimated beats against reference beats: one-to-one matches within
    +/- window_s (beats are much further apart than the window, so greedy matching is exact)."""
    reference, estimated = np.asarray(reference), np.asarray(estimated)
    if len(reference) == 0 or len(estimated) == 0:
        return 0.0
    used = np.zeros(len(estimated), dtype=bool)
    hits = 0
    for r in reference:
        free = np.flatnonzero(~used & (np.abs(estimated - r) <= window_s))
        if len(free):
            used[free[np.argmin(np.abs(estimated[free] - r))]] = True
            hits += 1
    precision, recall = hits / len(estimated), hits / len(reference)
    return 0.0 if hits == 0 else 2 * precision * recall / (precision + recall)


def numba_cache_files():
    """How many compiled-function index files numba has cached for librosa (0: it will compile)."""
    spec = importlib.util.find_spec("librosa")
    return sum(len(list(Path(d).rglob("*.nbi"))) for d in spec.submodule_search_locations)


if __name__ == "__main__":
    t = time.perf_counter()
    import librosa  # noqa: F401  (lazy: most of the cost comes with the first call)

    t1 = time.perf_counter()
    result = analyze(sys.argv[1])
    print(json.dumps({"import_s": t1 - t, "first_call_s": time.perf_counter() - t1, "tempo_bpm": result["tempo_bpm"]}))
