"""crystalbox.verify"""
