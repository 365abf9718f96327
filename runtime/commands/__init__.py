"""The `navrun` commands that use the loop without driving a robot: check, bench, bench-preprocess
and replay (a recording's frames through a model)."""
