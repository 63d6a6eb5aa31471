"""crystalbox.compare"""
