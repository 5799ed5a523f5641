//! The `choreo` binary: parse the command line, run, map errors to an exit code.

/// Counts heap bytes, so that `choreo scale` can report each stage's peak memory.
#[global_allocator]
static ALLOC: choreo::util::alloc::CountingAllocator = choreo::util::alloc::CountingAllocator;

fn main() -> std::process::ExitCode {
    choreo::cli::main()
}
