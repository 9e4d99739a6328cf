"""Recording runs to MCAP bags: the writer, the file format, metadata and recovery."""
