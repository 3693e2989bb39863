// mugshot.v1 as deployed clients see it, against the committed schema
// tests/wire/golden/mugshot_v1_schema.txt: every message field's number,
// type and label, every enum value's number, every method's types and
// streaming. Python and C++ clients built from an older proto decode by
// these numbers, so a renumbered, retyped or removed field breaks them while
// every test built from today's proto still passes; this one fails.
//   - A removed, renumbered or retyped entry is incompatible: it belongs in a
//     new package (mugshot.v2), not in v1.
//   - A new field, value, message or method is compatible: pin it by
//     running this test once with MUGSHOT_WRITE_GOLDEN=1.
#include <gtest/gtest.h>

#include <google/protobuf/descriptor.h>

#include <optional>
#include <set>
#include <sstream>
#include <string>

#include "golden.h"
#include "mugshot/v1/mugshot.pb.h"

namespace {

namespace pb = google::protobuf;

void AddMessage(const pb::Descriptor* m, std::set<std::string>* out) {
  out->insert("message " + m->full_name());
  for (int i = 0; i < m->field_count(); ++i) {
    const pb::FieldDescriptor* f = m->field(i);
    std::string type = f->type_name();
    if (f->message_type()) type += " " + f->message_type()->full_name();
    if (f->enum_type()) type += " " + f->enum_type()->full_name();
    const char* label = f->is_repeated() ? "repeated"
                        : f->has_presence() && !f->containing_oneof()
                            ? "optional"
                            : "singular";
    std::string oneof;
    if (f->real_containing_oneof()) {
      oneof = " oneof " + std::string(f->real_containing_oneof()->name());
    }
    out->insert("field " + f->full_name() + " = " +
                std::to_string(f->number()) + " " + label + " " + type +
                oneof);
  }
  for (int i = 0; i < m->nested_type_count(); ++i) {
    AddMessage(m->nested_type(i), out);
  }
  for (int i = 0; i < m->enum_type_count(); ++i) {
    const pb::EnumDescriptor* e = m->enum_type(i);
    for (int v = 0; v < e->value_count(); ++v) {
      out->insert("value " + e->value(v)->full_name() + " = " +
                  std::to_string(e->value(v)->number()));
    }
  }
}

std::set<std::string> Schema() {
  const pb::FileDescriptor* file =
      mugshot::v1::ClassifyRequest::descriptor()->file();
  std::set<std::string> out;
  out.insert("package " + std::string(file->package()));
  for (int i = 0; i < file->message_type_count(); ++i) {
    AddMessage(file->message_type(i), &out);
  }
  for (int i = 0; i < file->enum_type_count(); ++i) {
    const pb::EnumDescriptor* e = file->enum_type(i);
    for (int v = 0; v < e->value_count(); ++v) {
      out.insert("value " + e->value(v)->full_name() + " = " +
                 std::to_string(e->value(v)->number()));
    }
  }
  for (int i = 0; i < file->service_count(); ++i) {
    const pb::ServiceDescriptor* s = file->service(i);
    for (int m = 0; m < s->method_count(); ++m) {
      const pb::MethodDescriptor* md = s->method(m);
      out.insert("rpc " + md->full_name() + " (" +
                 (md->client_streaming() ? "stream " : "") +
                 md->input_type()->full_name() + ") returns (" +
                 (md->server_streaming() ? "stream " : "") +
                 md->output_type()->full_name() + ")");
    }
  }
  return out;
}

TEST(ProtoCompatTest, TheV1SchemaKeepsEveryNumberTypeAndMethod) {
  const std::string golden = "wire/golden/mugshot_v1_schema.txt";
  const std::set<std::string> now = Schema();
  std::string fresh;
  for (const std::string& line : now) fresh += line + "\n";
  const std::optional<std::string> text =
      mugshot::testing::ReadGolden(golden, fresh);
  ASSERT_TRUE(text) << "missing " << mugshot::testing::GoldenPath(golden);
  std::istringstream in(*text);
  std::set<std::string> pinned;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty()) pinned.insert(line);
  }
  std::string removed, added;
  for (const std::string& line : pinned) {
    if (!now.count(line)) removed += "\n  " + line;
  }
  for (const std::string& line : now) {
    if (!pinned.count(line)) added += "\n  " + line;
  }
  EXPECT_TRUE(removed.empty())
      << "mugshot.v1 lost or changed what deployed clients rely on (an "
         "incompatible change belongs in mugshot.v2):"
      << removed;
  EXPECT_TRUE(added.empty())
      << "mugshot.v1 gained entries that are not pinned yet (compatible: "
         "run this test once with MUGSHOT_WRITE_GOLDEN=1):"
      << added;
  EXPECT_GT(pinned.size(), 100u);
}

}  // namespace
