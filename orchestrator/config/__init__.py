"""The study: the TOML file merged over ``default_study.toml``, every setting validated (``StudyError`` names it)."""
