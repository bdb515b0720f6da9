"""Pictures for people: PNGs and contact sheets (images) and plots (plots)."""
