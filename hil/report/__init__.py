"""What a run leaves: decoded traces, the recorder, logs and plots."""
