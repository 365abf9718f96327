"""Camera sources. Each hands out only its newest frame and counts the frames it dropped."""
