"""The on-robot process. It never imports torch or export."""
