"""Tables -> Markdown, plots."""
