#include "server/request_parse_errors.h"

#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "frametree/v1/frametree.grpc.pb.h"
#include "google/protobuf/descriptor.h"
#include "server/errors.h"

namespace frametree::server {
namespace {

using grpc::experimental::InterceptionHookPoints;

class ParseErrorInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit ParseErrorInterceptor(std::string method) : method_(std::move(method)) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::POST_RECV_MESSAGE)) {
      // A request arrived (the hook runs only then) but did not deserialize.
      if (methods->GetRecvMessage() == nullptr) unparsed_ = true;
    }
    if (unparsed_ && methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS)) {
      methods->ModifySendStatus(Status());
    }
    methods->Proceed();
  }

 private:
  grpc::Status Status() const {
    // "/frametree.v1.FrameTree/Lookup" -> "Lookup" -> its request type.
    const std::string name = method_.substr(method_.rfind('/') + 1);
    const google::protobuf::ServiceDescriptor* service =
        google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
            v1::FrameTree::service_full_name());
    const google::protobuf::MethodDescriptor* method =
        service == nullptr ? nullptr : service->FindMethodByName(name);
    const std::string type =
        method != nullptr ? method->input_type()->full_name() : std::string("the request message");
    v1::ErrorDetail detail;
    detail.set_field("request");
    return ToGrpcStatus(WithDetail(
        absl::InvalidArgumentError(absl::StrCat(
            "request: the body of ", name, " is not a valid ", type,
            " (corrupt, or the client was built from another version of frametree.proto)")),
        detail));
  }

  const std::string method_;
  bool unparsed_ = false;
};

}  // namespace

grpc::experimental::Interceptor* RequestParseErrors::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  static constexpr absl::string_view kPrefix = "/frametree.v1.FrameTree/";
  if (info->method() == nullptr || !absl::StartsWith(info->method(), kPrefix)) return nullptr;
  return new ParseErrorInterceptor(info->method());
}

}  // namespace frametree::server
