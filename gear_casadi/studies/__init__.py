"""Parameter studies: families of frequency-response curves over a model parameter."""
