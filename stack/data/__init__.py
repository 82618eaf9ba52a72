"""Training data: the dataset format, its generation and its reader."""
