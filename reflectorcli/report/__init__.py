"""Reports: terminal summaries, plots and survey sheets, built from library results."""
