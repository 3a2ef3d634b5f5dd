"""Plant node of flutter-str."""
