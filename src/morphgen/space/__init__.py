"""Spaces of morphologies without a simulator: seeded designs over a box (``designs``) and which
parameter matters in the scores over them (``decomposition``: main and total effects)."""
