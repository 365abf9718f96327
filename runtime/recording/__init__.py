"""Recordings of drives (docs/record.md): the writer behind `--record`, the reader, their MCAP
schema, and the `replay:` camera that drives a recording's frames again."""
