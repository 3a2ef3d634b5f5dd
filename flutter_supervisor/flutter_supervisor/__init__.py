"""Supervisor node of flutter-str."""
