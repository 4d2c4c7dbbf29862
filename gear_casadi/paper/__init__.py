"""The reference paper's figures (Al-shyyab & Kahraman 2005, Figs. 3-24), recomputed."""
