"""
From flow to moving regions: the motion mask and its blobs.

The seed's threshold of ``|V|^2`` and median filter (``segmentation``), the
motion evidence that holds on a real camera (``motion_evidence``) and the
blob analysis of the mask, one table row per moving region (``blobs``).

May import: formats, intake, flow.
"""
