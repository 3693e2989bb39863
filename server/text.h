// The rules for text a client sends (object names, metadata) and the one
// way such text reaches a log line or a status message.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "mugshot/core/status.h"

namespace mugshot::server {

// Valid UTF-8; with allow_control false, also no control character (C0, DEL,
// C1). `what` names the field in the error. kInvalidArgument otherwise.
Status ValidateText(std::string_view s, std::string_view what,
                    bool allow_control);
bool IsValidUtf8(std::string_view s);

// The rule for a new object name (AddView, AddViews):
// - 1..kMaxObjectNameBytes bytes of valid UTF-8;
// - no control character, and no invisible formatting character: zero-width
//   spaces and joiners, bidirectional embeddings, overrides and isolates
//   (U+202E makes "gel.exe" display as "exe.leg"), the BOM, soft hyphens;
// - no leading or trailing white space (" mug" and "mug" would be two
//   objects that print alike); white space inside is allowed;
// - not "unknown" in any ASCII case: that is the label Classify returns when
//   it recognises nothing.
// kInvalidArgument, saying which rule failed, otherwise. The name is never
// changed (trimmed, folded): a client gets back exactly what it stored.
inline constexpr std::size_t kMaxObjectNameBytes = 128;
Status ValidateObjectName(std::string_view name);

// The rule for a name that only looks a stored object up (DeleteObject):
// 1..kMaxObjectNameBytes bytes of valid UTF-8 without control characters,
// which every name stored by any version satisfies, so that an object whose
// name an older version accepted can still be deleted.
Status ValidateNameLookup(std::string_view name);

// Client text as it may appear in a log line or a status message: at most
// max_bytes of it, with control characters, invisible formatting characters
// and backslashes escaped (\n, \x1b, \u{202e}, \\) and invalid UTF-8 bytes as
// \xNN, so that no client string can forge a log line, move a terminal's
// cursor, or overflow gRPC's metadata; a longer string ends in
// "...(N bytes)".
inline constexpr std::size_t kMaxEchoBytes = 96;
std::string Printable(std::string_view s, std::size_t max_bytes = kMaxEchoBytes);

}  // namespace mugshot::server
