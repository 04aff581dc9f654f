"""Studies built on the batch simulator."""
