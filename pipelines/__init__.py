"""Multi-step jobs composed from library parts (installed as ``sgmos_tools.pipelines``), reporting progress."""
