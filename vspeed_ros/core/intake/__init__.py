"""
Frames in: sources, decoding, frame buffers and time stamps.

The unit every source yields (``frame``); video files, image folders, V4L2
devices and streams (``sources``); decoding in a child process with the
frames in shared memory (``decoder``, ``decoder_child``); the allocator policy
for frame-sized buffers (``allocator``); frame time stamps checked before they
reach a speed (``timebase``).

May import: formats.
"""
