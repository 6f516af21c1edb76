"""Units of work that are cached by content and run in parallel: the machinery of the
sweep's cells and of the fit's, one for both.

* :mod:`.keys`: the content-hash keys (file digests, the code's digest, versions);
* :mod:`.folder`: an output folder that is also the cache of finished units
  (:class:`~.folder.CellFolder`: resume, ``--force``), each unit stored all or nothing;
* :mod:`.pool`: running units in this process, in local worker processes (``--jobs``)
  or on a Dask cluster (``--scheduler``, :mod:`.cluster`).
"""
