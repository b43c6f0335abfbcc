"""Scenarios: the packaged test manoeuvres (*.toml) beside their code, their evaluations
and the FMVSS 126 series."""
