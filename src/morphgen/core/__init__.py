"""The foundations every layer stands on, loading no simulator: the registry pattern (``registry``),
setting checks (``checks``), episode seeds (``seeds``), CPU-independent arithmetic (``fixedmath``)
and the pinned math kernels (``kernels``), stopping on signals (``stopping``), lazy package names
(``lazy``) and the one edge where old names are read as today's (``renames``)."""
