"""The task executor: resumable task lists in-process, on a process pool or on Ray."""
