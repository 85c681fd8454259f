"""Bottom layer: number and input checks, whole-file writes and bounded readers, threads, the extras' hints."""
