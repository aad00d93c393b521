/* How the AVR builds compile the generated MAVLink library (build/protocol/c): forced in ahead
 * of every AVR source by the Makefile (-include), so rc_link.c and the harness see the same
 * configuration without a line of theirs changing.
 *
 * avr-gcc keeps `static const` data in RAM (the ATmega2560's flash is a separate address
 * space), and two of the library's tables would cost 2.6 KB of the 8 KB:
 *   - the message table (MAVLINK_MESSAGE_CRCS: CRC extra and lengths of every message of the
 *     dialect and common.xml, 270 entries, 2160 B) that the parser looks each frame's id up
 *     in: kept whole, but in flash, behind the lookup of mavlink_avr.c (MAVLINK_GET_MSG_ENTRY);
 *   - the library's own signing code (and with it a 256 B SHA-256 table in every source that
 *     parses or packs): left out (MAVLINK_NO_SIGN_PACKET, MAVLINK_NO_SIGNATURE_CHECK). rc_link
 *     signs and checks frames itself (docs/signing.md) with its own SHA-256, table in flash
 *     (src/rc_link_sha256.h); it leaves mavlink_status_t.signing NULL, with which the library
 *     hands on every frame unchecked. The host build keeps the library's defaults; the
 *     behaviour is the same.
 */
#ifndef MAVLINK_AVR_H
#define MAVLINK_AVR_H

#include <stdint.h>

#include "mavlink_types.h"

#define MAVLINK_NO_SIGN_PACKET
#define MAVLINK_NO_SIGNATURE_CHECK
#define MAVLINK_GET_MSG_ENTRY

/* The table entry of msgid, or NULL for an id the dialect does not have. The entry is a copy
 * out of flash in one static slot, valid until the next call: call from one context only (the
 * main loop; never from an interrupt). */
const mavlink_msg_entry_t *mavlink_get_msg_entry(uint32_t msgid);

#endif /* MAVLINK_AVR_H */
