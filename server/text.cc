#include "text.h"

#include <spdlog/fmt/fmt.h>

namespace mugshot::server {
namespace {

// Number of bytes of the UTF-8 sequence starting with lead byte c, 0 if c
// cannot start one.
int Utf8Length(unsigned char c) {
  if (c < 0x80) return 1;
  if (c >= 0xC2 && c <= 0xDF) return 2;
  if (c >= 0xE0 && c <= 0xEF) return 3;
  if (c >= 0xF0 && c <= 0xF4) return 4;
  return 0;
}

// Decodes one code point at s[i]; returns its length, 0 when malformed
// (overlong, surrogate, beyond U+10FFFF, truncated).
int DecodeUtf8(std::string_view s, std::size_t i, uint32_t* cp) {
  const auto* u = reinterpret_cast<const unsigned char*>(s.data());
  const int len = Utf8Length(u[i]);
  if (len == 0 || i + len > s.size()) return 0;
  if (len == 1) {
    *cp = u[i];
    return 1;
  }
  uint32_t v = u[i] & (0x7F >> len);
  for (int k = 1; k < len; ++k) {
    if ((u[i + k] & 0xC0) != 0x80) return 0;
    v = (v << 6) | (u[i + k] & 0x3F);
  }
  static constexpr uint32_t kMin[] = {0, 0, 0x80, 0x800, 0x10000};
  if (v < kMin[len] || v > 0x10FFFF || (v >= 0xD800 && v <= 0xDFFF)) return 0;
  *cp = v;
  return len;
}

bool IsControl(uint32_t cp) {
  return cp < 0x20 || cp == 0x7F || (cp >= 0x80 && cp <= 0x9F);
}

// Characters that render as nothing or reorder what follows them (Unicode
// category Cf in the ranges a name could carry, plus the Mongolian vowel
// separator).
bool IsInvisibleFormat(uint32_t cp) {
  return cp == 0x00AD || cp == 0x061C || cp == 0x180E ||
         (cp >= 0x200B && cp <= 0x200F) || (cp >= 0x202A && cp <= 0x202E) ||
         (cp >= 0x2060 && cp <= 0x2064) || (cp >= 0x2066 && cp <= 0x206F) ||
         cp == 0xFEFF || (cp >= 0xFFF9 && cp <= 0xFFFB);
}

// Unicode White_Space outside the controls.
bool IsWhiteSpace(uint32_t cp) {
  return cp == 0x20 || cp == 0xA0 || cp == 0x1680 ||
         (cp >= 0x2000 && cp <= 0x200A) || cp == 0x2028 || cp == 0x2029 ||
         cp == 0x202F || cp == 0x205F || cp == 0x3000;
}

bool EqualsIgnoringAsciiCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    char x = a[i], y = b[i];
    if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
    if (y >= 'A' && y <= 'Z') y = static_cast<char>(y - 'A' + 'a');
    if (x != y) return false;
  }
  return true;
}

Status ValidateNameBytes(std::string_view name) {
  if (name.empty()) return InvalidArgumentError("object name is empty");
  if (name.size() > kMaxObjectNameBytes) {
    return InvalidArgumentError(
        fmt::format("object name is {} bytes long; the limit is {}",
                    name.size(), kMaxObjectNameBytes));
  }
  return ValidateText(name, "object name", /*allow_control=*/false);
}

}  // namespace

Status ValidateText(std::string_view s, std::string_view what,
                    bool allow_control) {
  for (std::size_t i = 0; i < s.size();) {
    uint32_t cp = 0;
    const int len = DecodeUtf8(s, i, &cp);
    if (len == 0) {
      return InvalidArgumentError(
          fmt::format("{} is not valid UTF-8 (bad byte at offset {})", what, i));
    }
    if (!allow_control && IsControl(cp)) {
      return InvalidArgumentError(fmt::format(
          "{} contains control character U+{:04X} at offset {}", what, cp, i));
    }
    i += len;
  }
  return OkStatus();
}

bool IsValidUtf8(std::string_view s) {
  return ValidateText(s, "", /*allow_control=*/true).ok();
}

Status ValidateObjectName(std::string_view name) {
  MUGSHOT_RETURN_IF_ERROR(ValidateNameBytes(name));
  uint32_t first = 0, last = 0;
  for (std::size_t i = 0; i < name.size();) {
    uint32_t cp = 0;
    const int len = DecodeUtf8(name, i, &cp);  // valid: checked above
    if (IsInvisibleFormat(cp)) {
      return InvalidArgumentError(fmt::format(
          "object name contains invisible formatting character U+{:04X} at "
          "offset {}",
          cp, i));
    }
    if (i == 0) first = cp;
    last = cp;
    i += static_cast<std::size_t>(len);
  }
  if (IsWhiteSpace(first) || IsWhiteSpace(last)) {
    return InvalidArgumentError(
        "object name starts or ends with white space: \"" + Printable(name) +
        "\"");
  }
  if (EqualsIgnoringAsciiCase(name, "unknown")) {
    return InvalidArgumentError(
        "object name \"" + Printable(name) +
        "\" is reserved: Classify returns \"unknown\" for what it does not "
        "recognise");
  }
  return OkStatus();
}

Status ValidateNameLookup(std::string_view name) {
  return ValidateNameBytes(name);
}

std::string Printable(std::string_view s, std::size_t max_bytes) {
  std::string out;
  std::size_t i = 0;
  while (i < s.size() && out.size() < max_bytes) {
    uint32_t cp = 0;
    const int len = DecodeUtf8(s, i, &cp);
    if (len == 0) {
      out += fmt::format("\\x{:02x}", static_cast<unsigned char>(s[i]));
      ++i;
      continue;
    }
    if (cp == '\\') {
      out += "\\\\";
    } else if (cp == '\n') {
      out += "\\n";
    } else if (cp == '\r') {
      out += "\\r";
    } else if (cp == '\t') {
      out += "\\t";
    } else if (cp < 0x80 && IsControl(cp)) {
      out += fmt::format("\\x{:02x}", cp);
    } else if (IsControl(cp) || IsInvisibleFormat(cp) || cp == 0x2028 ||
               cp == 0x2029) {
      out += fmt::format("\\u{{{:04x}}}", cp);
    } else {
      out.append(s.substr(i, static_cast<std::size_t>(len)));
    }
    i += static_cast<std::size_t>(len);
  }
  if (i < s.size()) out += fmt::format("...({} bytes)", s.size());
  return out;
}

}  // namespace mugshot::server
