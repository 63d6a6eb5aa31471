"""crystalbox.scenes"""
