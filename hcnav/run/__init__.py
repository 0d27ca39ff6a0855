"""``hcnav run``: a paper scenario end to end, with a result, plots and a message log."""
