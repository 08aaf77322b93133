"""Figures, front.html and the PDF reports, drawn from the front they are given."""
