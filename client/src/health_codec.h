// Hand encoding of the two grpc.health.v1 messages:
//   message HealthCheckRequest  { string service = 1; }
//   message HealthCheckResponse { ServingStatus status = 1; }
// Private to the client library (and its unit test).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace mugshot::client::internal {

inline void AppendVarint(uint64_t v, std::string* out) {
  while (v >= 0x80) {
    out->push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<char>(v));
}

// Reads a varint at *pos; nullopt on truncation or more than 10 bytes.
inline std::optional<uint64_t> ReadVarint(std::string_view b, size_t* pos) {
  uint64_t v = 0;
  for (int shift = 0; shift < 70 && *pos < b.size(); shift += 7) {
    const auto byte = static_cast<uint8_t>(b[(*pos)++]);
    v |= static_cast<uint64_t>(byte & 0x7f) << shift;
    if ((byte & 0x80) == 0) return v;
  }
  return std::nullopt;
}

inline std::string EncodeHealthCheckRequest(std::string_view service) {
  std::string out;
  if (service.empty()) return out;  // proto3 omits default values
  out.push_back(0x0a);              // field 1, length-delimited
  AppendVarint(service.size(), &out);
  out.append(service);
  return out;
}

// The status value (0 UNKNOWN, 1 SERVING, 2 NOT_SERVING, 3 SERVICE_UNKNOWN),
// skipping unknown fields as protobuf does; nullopt when malformed.
inline std::optional<int> DecodeHealthCheckResponse(std::string_view b) {
  size_t pos = 0;
  int status = 0;
  while (pos < b.size()) {
    const std::optional<uint64_t> key = ReadVarint(b, &pos);
    if (!key) return std::nullopt;
    const uint64_t field = *key >> 3;
    const int type = static_cast<int>(*key & 7);
    if (type == 0) {
      const std::optional<uint64_t> v = ReadVarint(b, &pos);
      if (!v) return std::nullopt;
      if (field == 1) status = static_cast<int>(*v);
    } else if (type == 2) {
      const std::optional<uint64_t> len = ReadVarint(b, &pos);
      if (!len || *len > b.size() - pos) return std::nullopt;
      pos += *len;
    } else if (type == 5) {
      if (b.size() - pos < 4) return std::nullopt;
      pos += 4;
    } else if (type == 1) {
      if (b.size() - pos < 8) return std::nullopt;
      pos += 8;
    } else {
      return std::nullopt;  // groups are not used by this message
    }
  }
  return status;
}

}  // namespace mugshot::client::internal
