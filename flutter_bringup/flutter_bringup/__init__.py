"""Scenario runner and scenario files of flutter-str."""
