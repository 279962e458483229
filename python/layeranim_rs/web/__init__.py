"""The local web pages: skeleton fitting in two orthogonal views (``layeranim fit``)
and the animation viewer (``layeranim view``), served by :mod:`.server`."""
