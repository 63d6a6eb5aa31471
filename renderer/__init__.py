"""crystalbox.renderer"""
