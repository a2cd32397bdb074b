"""Write and read ROS 2 bags in the rosbag2 MCAP layout (as Jazzy's ``ros2 bag`` does).

A bag is a directory ``<name>/`` holding ``metadata.yaml`` (rosbag2 metadata
version 9) and one MCAP file ``<name>_0.mcap`` (profile ``ros2``, schemas
``pkg/msg/Type`` in ``ros2msg`` encoding, CDR channels carrying the
``offered_qos_profiles`` and ``topic_type_hash`` metadata, and a ``rosbag2``
metadata record with the serialized bag metadata).  ``ros2 bag play``,
``ros2 bag info``, Foxglove, rosbags and mcap-ros2-support read it.

This is a plain library: it creates no ROS node or context.  rclpy is imported
only lazily, for its CDR (de)serialisation in :meth:`BagWriter.write` and
:meth:`BagMessage.decode`; :func:`message_class` imports the class of a message
type only from an installed interface package (an allow-list, see there).

Order: :class:`BagWriter` writes the messages in non-decreasing log time (a bounded
reorder buffer, see there); :func:`check_message_order` checks a bag as
``mcap doctor --strict-message-order`` does.  Reading (:func:`read_bag`,
:func:`bag_info`) goes through ``rosbags.rosbag2.Reader`` (module :mod:`.reader`
says what it adds); the files of a bag are merged in log-time order.

Crash safety: :class:`BagWriter` writes into ``<name>.partial/`` and only on
:meth:`BagWriter.close` finalises the MCAP summary, writes ``metadata.yaml``
(temp file + ``os.replace``), fsyncs, and renames the directory to ``<name>/``.
So a directory ``<name>/`` always holds a complete bag, and an interrupted
write leaves ``<name>.partial/`` (no ``metadata.yaml``), which
:func:`read_bag` / :func:`bag_info` reject with :class:`UnfinishedBagError`.
Leaving a ``with BagWriter(...)`` block by an exception aborts the same way.

SUMMARY_OFFSET_WITHOUT_GROUP: mcap 1.6.0's ``Writer.finish()`` writes a SummaryOffset for
every enabled index group even when it is empty, so the default ``IndexType.ALL`` points
one at a non-existent AttachmentIndex group (and at ChunkIndex when no message was written);
rosbags' writer skips empty groups.  We use ``index_types=CHUNK|MESSAGE|METADATA`` (we write
no attachments) and write a bag without messages unchunked, with only the groups it has.

CDR: :meth:`BagWriter.write` serialises with ``rclpy.serialization`` and re-encodes the
result with rosbags' serializer: same layout, but rclpy (rmw_fastrtps) leaves padding bytes
uninitialised and sizes the buffer by Fast CDR's estimate (trailing slack after empty
sequences), which makes its bytes irreproducible and rejected by rosbags' size check.  The
re-encoded bytes are the exact payload with zero padding; rclpy decodes them to an equal message.
"""


from .check import check_message_order
from .format import (METADATA_FILE, METADATA_VERSION, PARTIAL_SUFFIX, BagError,
                     UnfinishedBagError, message_class)
from .reader import BagMessage, bag_files, bag_info, is_finished, read_bag
from .writer import DEFAULT_REORDER_DEPTH, BagWriter, LogTimeOrderError

__all__ = [
    'BagError',
    'BagMessage',
    'BagWriter',
    'DEFAULT_REORDER_DEPTH',
    'LogTimeOrderError',
    'METADATA_FILE',
    'METADATA_VERSION',
    'PARTIAL_SUFFIX',
    'UnfinishedBagError',
    'bag_files',
    'bag_info',
    'check_message_order',
    'is_finished',
    'message_class',
    'read_bag',
]
