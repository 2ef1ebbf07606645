"""One module per CLI sub-command besides ``info``; each defines ``run(args) -> int``."""
