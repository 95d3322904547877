"""`imlectl sweep`: a grid of imlectl CLI stages (train -> eval) run as jobs on Ray, under one sweep folder."""
