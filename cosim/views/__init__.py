"""What a run looks like: ``figures`` (the figures of one run, Figs. 2-4), ``animate`` (``cosim
animate``: the arm's MP4/GIF clips) and ``demo`` (``cosim demo``: the open-loop plant). Nothing
is imported here, so matplotlib loads only when a figure is drawn."""
