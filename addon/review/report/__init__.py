"""The review report: its numbers, figures, HTML and the whole page."""
