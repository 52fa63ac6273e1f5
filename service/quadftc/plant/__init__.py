"""The plant side: the FMU it flies and the runner that loads any FMU through fmpy."""
