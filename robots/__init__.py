"""Models: the templates (robots.templates) and the Minitaur (robots.minitaur).

Note: PyPI has an unrelated package named ``robots``; this is tripedal's.
"""
