"""Demonstrations: the scripted demonstrator, dataset collection and hub helpers."""
