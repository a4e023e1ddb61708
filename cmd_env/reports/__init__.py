"""Generated reports: ``cmd-bench check-paper`` (paper_checks), ``cmd-bench figures`` (figures,
baseline_figures); stable number formatting for checked-in reports (formatting)."""
