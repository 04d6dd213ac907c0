"""File readers: each turns one format into SI units in the file's own axes."""
