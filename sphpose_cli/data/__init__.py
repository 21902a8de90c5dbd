"""Datasets: the BOP reader/writer (`bop`), image I/O (`images`), converters and the renderer."""
