"""Learning from people and judging with them: the console's teach and study pages, `tbsnav study`."""
