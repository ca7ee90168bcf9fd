"""What a person sees in a terminal: the live status line and the pilot's log lines."""
