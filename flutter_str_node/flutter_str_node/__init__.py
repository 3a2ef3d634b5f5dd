"""Self-tuning regulator node of flutter-str."""
