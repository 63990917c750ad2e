"""The study behind ``rpose reproduce``: synthetic experiment set-ups, the study, notebook runs."""
