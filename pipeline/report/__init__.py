"""Figures and sheets that summarise pipeline outputs for people to look at."""
